"""The front-door contract of docs/reference/api.md, run against the installed package from
outside the checkout (CI runs it from an empty folder)."""

from importlib import resources

import numpy as np

import highrate

rig = highrate.load_rig("dropbear-ds8")
assert rig.modes(pin_position_m=0.1, count=3).shape == (3,)
model = rig.reduce(pin_position_m=0.1)
assert model.k_n_m > 0 and model.m_kg > 0 and 20 < model.frequency_hz < 50
pmap = rig.position_map()
f = float(pmap.frequency_at(0.1))
assert abs(float(pmap.position_at(f).position_m) - 0.1) < 1e-9
data = resources.files("highrate") / "data" / "dropbear-ds8" / "steps10_test0.txt.gz"
with resources.as_file(data) as path:
    rec = highrate.read_recording(path)  # as the contract writes it: a DROPBEAR file's volts
    with_rig = highrate.read_recording(path, rig)  # ... and with the rig's own instrumentation
np.testing.assert_array_equal(rec.acceleration_m_s2, with_rig.acceleration_m_s2)
res = highrate.estimate(rec.acceleration_m_s2, fs_hz=rec.fs_hz, rig=rig)
assert res.frequency_hz.shape == res.position_m.shape == res.position_std_m.shape
res.save("r.h5")
res.plot("r.png")
tracker = highrate.Tracker(rig, fs_hz=rec.fs_hz)
block = tracker.process(rec.acceleration_m_s2[:5000])
again = highrate.Tracker(rig, fs_hz=rec.fs_hz)
steps = [again.step(float(a)).position_m for a in rec.acceleration_m_s2[:5000]]
np.testing.assert_array_equal(np.array(steps), block.position_m)
print("front door: ok")

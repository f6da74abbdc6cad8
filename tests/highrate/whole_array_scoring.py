"""A whole-array implementation of the scoring, kept fixed: the oracle of
`test_scoring_streaming`.

Every function takes whole arrays and the detector runs on the full-rate true position; the
streaming scoring reads the same run a slice at a time and must give the same figures. The
docstrings are cut to their first lines.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from highrate.evaluation.references import (
    MIN_SEARCH_HZ,
    SCORE_SKIP_S,
    AccuracySummary,
    Dwell,
    DwellAccuracy,
    detect_dwells_reference,
    dwell_reference_frequency_hz,
)
from highrate.evaluation.score import Scores
from highrate.evaluation.tracking import MAX_LAG_S, TrackingAccuracy

POSITION_BIAS_NOTE_M = 0.005


def reference_frequencies_hz(
    acceleration: np.ndarray,
    dwells: Sequence[Dwell],
    band_hz: tuple[float, float] | None = None,
    min_search_hz: float = MIN_SEARCH_HZ,
    max_search_hz: float = math.inf,
) -> np.ndarray:
    """Offline reference frequency of every dwell (see :func:`dwell_reference_frequency_hz`)."""
    a = np.asarray(acceleration, dtype=float)
    out = np.full(len(dwells), math.nan)
    for i, d in enumerate(dwells):
        try:
            out[i] = dwell_reference_frequency_hz(a[d.start : d.stop], d.fs_hz, band_hz,
                                                  min_search_hz=min_search_hz,
                                                  max_search_hz=max_search_hz)
        except ValueError:
            pass
    return out


#: Stands in for +inf (a missing estimate) inside the interpolation of `_percentile`.
_HUGE = 1e300


def _percentile(values: np.ndarray, q: float) -> float:
    """Percentile by linear interpolation (numpy's default), with +inf entries allowed."""
    v = np.asarray(values, dtype=float)
    finite = np.isfinite(v)
    if finite.all():
        return float(np.percentile(v, q))
    value = float(np.percentile(np.where(finite, v, _HUGE), q))
    return math.inf if value > np.max(v[finite], initial=-math.inf) else value


def _settle_time_s(rel_err: np.ndarray, tolerance: float, fs_hz: float) -> float:
    """Time from the segment start until |error| stays <= tolerance to the end (NaN: never)."""
    bad = ~(rel_err <= tolerance)  # NaN counts as bad
    if not bad.any():
        return 0.0
    last = int(np.flatnonzero(bad)[-1])
    if last == rel_err.size - 1:
        return math.nan
    return (last + 1) / fs_hz


def accuracy(
    frequency_hz: np.ndarray,
    dwells: Sequence[Dwell],
    reference_hz: Sequence[float],
    *,
    position_m: np.ndarray | None = None,
    true_position_m: np.ndarray | None = None,
    skip_s: float = SCORE_SKIP_S,
    settle_tolerance: float = 0.01,
) -> AccuracySummary:
    """Accuracy of a per-sample frequency (and position) estimate against dwell references."""
    f = np.asarray(frequency_hz, dtype=float)
    if len(dwells) != len(reference_hz):
        raise ValueError("one reference frequency per dwell is needed")
    with_position = position_m is not None and true_position_m is not None
    rows: list[DwellAccuracy] = []
    pooled: list[np.ndarray] = []
    for dwell, ref in zip(dwells, reference_hz, strict=True):
        if dwell.stop > f.size:
            raise ValueError(f"dwell {dwell.index} ends after the estimate ({f.size} samples)")
        rel = np.abs(f[dwell.start : dwell.stop] - ref) / ref
        rel = np.where(np.isnan(rel), np.inf, rel)
        skip = min(round(skip_s * dwell.fs_hz), rel.size - 1)
        evaluated = rel[skip:]
        pooled.append(evaluated)
        pos_err = math.nan
        if with_position:
            est = np.asarray(position_m, dtype=float)[dwell.start + skip : dwell.stop]
            tru = np.asarray(true_position_m, dtype=float)[dwell.start + skip : dwell.stop]
            diff = np.abs(est - tru)
            pos_err = float(np.median(np.where(np.isnan(diff), np.inf, diff))) * 1e3
        rows.append(
            DwellAccuracy(
                dwell=dwell,
                reference_hz=float(ref),
                median_error=_percentile(evaluated, 50),
                p90_error=_percentile(evaluated, 90),
                settle_time_s=_settle_time_s(rel, settle_tolerance, dwell.fs_hz),
                position_error_mm=pos_err,
            )
        )
    if not rows:
        nan = math.nan
        return AccuracySummary((), nan, nan, nan, nan, nan, 0, nan)
    medians = np.array([r.median_error for r in rows])
    all_err = np.concatenate(pooled)
    settles = np.array([r.settle_time_s for r in rows])
    settled = settles[~np.isnan(settles)]
    pos = np.array([r.position_error_mm for r in rows])
    return AccuracySummary(
        dwells=tuple(rows),
        median_error=_percentile(medians, 50),
        p90_error=_percentile(medians, 90),
        pooled_median_error=_percentile(all_err, 50),
        pooled_p90_error=_percentile(all_err, 90),
        median_settle_s=float(np.median(settled)) if settled.size else math.nan,
        never_settled=int(np.isnan(settles).sum()),
        median_position_error_mm=float(np.median(pos)) if with_position else math.nan,
    )


def dwell_mask(n: int, dwells: Sequence[Dwell], skip_s: float = 0.0) -> np.ndarray:
    """True on the samples of the dwells, from `skip_s` after each start."""
    mask = np.zeros(n, dtype=bool)
    for d in dwells:
        mask[min(d.start + round(skip_s * d.fs_hz), d.stop):d.stop] = True
    return mask


def best_lag(estimate: np.ndarray, truth: np.ndarray, fs_hz: float,
             max_lag_s: float = MAX_LAG_S) -> tuple[float, float]:
    """(lag, RMSE at it): the delay L >= 0 for which est(t) best matches truth(t - L)."""
    def rmse_at(lag: int) -> float:
        e = estimate[lag:] - truth[: truth.size - lag]
        e = e[np.isfinite(e)]
        return float(np.sqrt(np.mean(e * e))) if e.size else math.inf

    most = min(int(round(max_lag_s * fs_hz)), max(estimate.size - 2, 0))
    grid = max(1, int(round(1e-3 * fs_hz)))
    lags = list(range(0, most + 1, grid))
    errors = [rmse_at(lag) for lag in lags]
    best = lags[int(np.argmin(errors))]
    fine = range(max(0, best - grid), min(most, best + grid) + 1)
    refined = min(fine, key=rmse_at)
    return refined / fs_hz, rmse_at(refined)


def tracking_accuracy(position_m: np.ndarray, true_position_m: np.ndarray, fs_hz: float,
                      dwells: Sequence[Dwell], position_std_m: np.ndarray | None = None
                      ) -> TrackingAccuracy:
    """Tracking figures of an estimate against the true position (see the module notes)."""
    est = np.asarray(position_m, dtype=float)
    tru = np.asarray(true_position_m, dtype=float)
    ok = np.isfinite(est) & np.isfinite(tru)
    nan = math.nan
    if not ok.any():
        return TrackingAccuracy(0.0, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan)
    e = est[ok] - tru[ok]
    sse = float(np.sum(e * e))
    rmse = math.sqrt(sse / e.size)
    truth_energy = float(np.sum(tru[ok] ** 2))
    snr = 10.0 * math.log10(truth_energy / sse) if sse > 0 else math.inf
    est_energy = float(np.sum(est[ok] ** 2))
    trac = float(np.dot(tru[ok], est[ok]) ** 2 / (truth_energy * est_energy)) \
        if truth_energy > 0 and est_energy > 0 else nan
    still = dwell_mask(est.size, dwells)
    moving = ok & ~still

    def rms(mask: np.ndarray) -> float:
        d = est[mask] - tru[mask]
        return float(np.sqrt(np.mean(d * d))) if d.size else nan

    lag, rmse_lag = best_lag(est, tru, fs_hz)
    coverage = coverage_dwell = half = nan
    if position_std_m is not None:
        sd = np.asarray(position_std_m, dtype=float)
        within = np.abs(est - tru) <= 2.0 * sd  # NaN or inf sigma: False / True as it says
        coverage = float(np.mean(within[ok]))
        scored = ok & dwell_mask(est.size, dwells, SCORE_SKIP_S)
        if scored.any():
            coverage_dwell = float(np.mean(within[scored]))
            half = float(np.median(2.0 * sd[scored]))
    return TrackingAccuracy(
        scored_fraction=float(ok.mean()), rmse_m=rmse, snr_db=snr, trac=trac,
        rmse_moving_m=rms(moving), rmse_dwell_m=rms(ok & still), lag_s=lag,
        rmse_at_lag_m=rmse_lag, coverage=coverage, coverage_dwell=coverage_dwell,
        half_width_dwell_m=half)


def unflagged_moves_note(motion: np.ndarray, dwells: Sequence[Dwell] | None,
                         motion_enabled: bool) -> str | None:
    """A note when the position channel shows moves that the conditioner did not flag."""
    if not dwells or not motion_enabled:
        return None
    fs = dwells[0].fs_hz
    missed, previous_stop = [], 0
    for d in dwells:
        window = motion[previous_stop: min(d.start + round(SCORE_SKIP_S * fs), motion.size)]
        if not window.any():
            missed.append(d)
        previous_stop = d.stop
    if not missed:
        return None
    return (f"the conditioner flagged no roller move before {len(missed)} of the {len(dwells)} "
            f"dwells the position channel shows (the first at {missed[0].start_s:.2f} s): the "
            "estimator's memory did not shorten there; for a roller that rolls more quietly "
            "than its background above the modes, lower [conditioning.motion] threshold")


def position_offset_note(position_m: np.ndarray, true_position_m: np.ndarray,
                         dwells: Sequence[Dwell] | None) -> str | None:
    """A note when the estimated position sits on one side of the measured one in every dwell."""
    if not dwells:
        return None
    signed = []
    for d in dwells:
        lo = min(d.start + round(SCORE_SKIP_S * d.fs_hz), d.stop - 1)
        diff = position_m[lo:d.stop] - true_position_m[lo:d.stop]
        diff = diff[np.isfinite(diff)]
        if diff.size:
            signed.append(float(np.median(diff)))
    if len(signed) < 3:
        return None
    errors = np.array(signed)
    bias = float(np.median(errors))
    same_side = np.all(np.sign(errors) == np.sign(bias))
    spread = float(np.std(errors))
    if not same_side or abs(bias) <= max(POSITION_BIAS_NOTE_M, 3.0 * spread):
        return None
    return (f"the estimated position lies on the same side of the position channel's in all "
            f"{errors.size} dwells, by {1e3 * bias:+.1f} mm (median over dwells; spread "
            f"{1e3 * spread:.1f} mm): a steady offset points at the position channel's zero "
            "(for a transducer in volts the rig's [instrumentation] position_m_per_v and "
            "position_offset_m, else the recording's own; highrate calibrate fits it) or at the "
            "map, not at the estimate")


def initial_stop_note(true_position_m: np.ndarray, fs_hz: float) -> str | None:
    """A note when the record begins with the roller standing still: that stop is not scored."""
    first = detect_dwells_reference(true_position_m, fs_hz, include_initial=True)[:1]
    if not first or first[0].start != 0:
        return None
    return (f"the stop the record begins with (0-{first[0].stop_s:.2f} s) has no accuracy "
            "figures: no move was seen before it, so the beam was not jolted into ringing")


def score_estimate(acceleration_m_s2: np.ndarray, true_position_m: np.ndarray, fs_hz: float,
                   frequency_hz: np.ndarray, position_m: np.ndarray | None,
                   position_std_m: np.ndarray | None,
                   map_range_hz: tuple[float, float] | None) -> Scores:
    """Dwell accuracy (against each dwell's FFT reference) and tracking accuracy of an estimate."""
    min_search, max_search = MIN_SEARCH_HZ, math.inf
    if map_range_hz is not None:
        min_search = 0.5 * map_range_hz[0]
        max_search = 1.25 * map_range_hz[1]
    dwells = detect_dwells_reference(true_position_m, fs_hz)
    references = reference_frequencies_hz(acceleration_m_s2, dwells, min_search_hz=min_search,
                                          max_search_hz=max_search)
    usable = np.isfinite(references)
    dwells = [d for d, ok in zip(dwells, usable, strict=True) if ok]
    references = references[usable]
    summary = None
    if dwells:
        summary = accuracy(frequency_hz, dwells, references, position_m=position_m,
                           true_position_m=true_position_m)
    tracking = None
    if position_m is not None:
        still = detect_dwells_reference(true_position_m, fs_hz, include_initial=True)
        tracking = tracking_accuracy(position_m, true_position_m, fs_hz, still, position_std_m)
    return Scores(summary, tracking, tuple(dwells), references if dwells else None)



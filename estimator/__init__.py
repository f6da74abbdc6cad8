"""Online parameter estimation of the reduced beam model: MRAS + concurrent learning.

After Hong, Laflamme, Dodson & Joyce (2021), "Online parameter estimation under non-persistent
excitations for high-rate dynamic systems", MSSP, with the corrections listed in
docs/estimator.md; history stacks after Chowdhary & Johnson (2011).

Public API
----------
EstimatorSettings, load_config, config_from_mapping   settings and their validation
Estimator                                             online use (blocks or single samples)
estimate, run_method, METHODS, DEFAULT_METHOD        batch use and the method registry
EstimationResult                                      what a run returns
regression_for, Regression                            the basis sigma, kappa; theta -> frequency
GramStack, ReferenceStack                             the history stacks on their own
"""

from estimator.core import (
    DEFAULT_METHOD,
    METHODS,
    EstimationResult,
    Estimator,
    MethodSpec,
    estimate,
    method_spec,
    run_method,
)
from estimator.errors import SettingsError
from estimator.regression import Regression, regression_for
from estimator.settings import (
    DEFAULT_STACK,
    STACKS,
    EstimatorConfig,
    EstimatorSettings,
    config_from_mapping,
    load_config,
    nominal_from_mapping,
)
from estimator.stacks import GramStack, HistoryStack, ReferenceStack

__all__ = [
    "DEFAULT_METHOD",
    "DEFAULT_STACK",
    "METHODS",
    "STACKS",
    "EstimationResult",
    "Estimator",
    "EstimatorConfig",
    "EstimatorSettings",
    "GramStack",
    "HistoryStack",
    "MethodSpec",
    "ReferenceStack",
    "Regression",
    "SettingsError",
    "config_from_mapping",
    "estimate",
    "load_config",
    "method_spec",
    "nominal_from_mapping",
    "regression_for",
    "run_method",
]

"""Errors that the command line reports as one line and exit code 2."""


class UserError(ValueError):
    """Bad input: a file, key, channel or option that is wrong. The message names it."""


def user_error_types() -> tuple[type[BaseException], ...]:
    """All exception types that mean "the input is wrong", gathered from the packages that exist.

    Core packages define their own error classes (they may not import `highrate`); each is a
    `ValueError` subclass living in ``<package>.errors``.
    """
    import importlib

    types: list[type[BaseException]] = [UserError]
    for module_name, class_names in (
        ("fem.errors", ("RigError",)),
        ("reduction.errors", ("ReductionError",)),
        ("maps.errors", ("MapError",)),
        ("estimator.errors", ("SettingsError",)),
    ):
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError:
            continue
        types.extend(getattr(module, name) for name in class_names if hasattr(module, name))
    return tuple(types)

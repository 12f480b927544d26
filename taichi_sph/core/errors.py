"""Errors the package raises."""


class SceneError(ValueError):
    """Bad input, found before any kernel runs: names the parameter, its value, what is allowed."""

    def __init__(self, parameter, value, allowed):
        self.parameter, self.value, self.allowed = parameter, value, allowed
        super().__init__(f"{parameter} = {value!r} is not allowed: {allowed}")


class SimulationError(RuntimeError):
    """A run went unstable; says where and when.  Data written so far stays readable."""

    def __init__(self, message, step=None, time=None, particle=None):
        self.step, self.time, self.particle = step, time, particle
        super().__init__(message)

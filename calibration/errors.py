"""What a calibration fit raises: the frames do not allow one, or nothing separates the target."""


class FitError(ValueError):
    """The frames do not allow a calibration (no frames, no target in any frame, not separable)."""


class Inseparable(FitError):
    """No hue window, minimum saturation and minimum value meet both budgets: the message names the
    background colours in the way and the frames that show them."""


class BelowBar(FitError):
    """Against the user's labels, no classifier meets the bar on the frames and on held-back frames: the
    message names the frames and their figures."""

"""The one error base of ``uavterrain.learn``."""


class LearnError(Exception):
    """Base of the errors of training data, models, training, cross-validation and scoring."""

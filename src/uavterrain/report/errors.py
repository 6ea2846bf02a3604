"""The one error base of ``uavterrain.report``."""


class ReportError(Exception):
    """Base of the errors of the paper's numbers, tables and metric files."""

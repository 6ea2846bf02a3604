"""Names that cross stage boundaries (the data contracts of ``docs/design.md``), in one place.

A stage that writes a column and the stages that read it import the name from here, so renaming
a metric or adding a view cannot leave one of them behind.
"""

#: the terrain metrics of the paper (Sec. III-C): vibration, angular velocity, power; the label
#: columns of ``data/labels.parquet`` and the outputs of every predictor
METRICS = ("m_z", "m_omega", "m_p")
#: the two views of a POI: the ground robot's camera and the drone's
VIEWS = ("ugv", "uav")

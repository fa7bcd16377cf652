"""Driver kit: write a device's methods, get a protocol-conformant Zenoh node (docs/drivers.md).

``gctl.drivers.kit`` holds the driver bases and the node; ``gctl.drivers.mirror`` follows other
devices' state publications; ``gctl.drivers.scpi_coils`` is the first real driver (coil currents
through SCPI current sources over PyVISA). Imports neither the simulator nor the analysis.
"""

"""The simulated instrument: a Zenoh node that answers the gctl protocol like a real rig."""

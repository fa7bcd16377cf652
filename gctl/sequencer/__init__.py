"""The sequencer: runs a campaign plan against a rig through the protocol only.

It never imports the simulator and never asks whether the rig is simulated: it sees devices.
"""

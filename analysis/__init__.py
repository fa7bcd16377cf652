"""Analysis: the apparatus model, ellipse fitting, campaign reduction and G.

Never imports ``sim_backend``: a real lab runs this without the simulator.
"""

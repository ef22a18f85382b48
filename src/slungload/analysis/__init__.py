"""The linearised coupled loop: the paper's predicted spectra, the true closed loop, gain tuning.

closed_loop.py  the paper's H (A17) and H̄ (A19) and the linearised plant + CTC (``slungload analyze``)
modes.py        labelled eigenvalues (which motion each mode is) and their summary
linear.py       plant and controller linearisations, continuous and sampled (delay, ZOH, lag) loops
evaluation.py   one gain set on those loops: spectra and the tilt check
placement.py    SDC gains by exact pole placement; PX4's equivalent slot gains
tune.py         the optimiser (``slungload tune``); cli.py its command line
reference_loop.py  the linearised loop the 'closed-loop-optimal' reference is planned for (control/clplan.py)

It joins the plant (model/pointmass.py) and the controllers (control/), as sim/ does for flight.
"""

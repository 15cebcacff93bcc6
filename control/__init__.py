"""The controller of the paper.

Control model, trajectory planning, flatness inverse, NMPC, disturbance observer and valve inverse.
"""

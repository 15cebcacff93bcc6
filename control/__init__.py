"""The controller of the paper: control model, trajectory planning, flatness inverse, NMPC, observer, valve inverse."""

"""The closed loop of the paper (twin sensors -> controller -> valve voltages -> twin) and the runner."""

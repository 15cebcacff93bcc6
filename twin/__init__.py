"""The plant: physical models of the pneumatic-muscle axis and its MuJoCo digital twin."""

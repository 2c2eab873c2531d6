"""Random conductivity fields: covariance functions and Karhunen–Loève expansions."""

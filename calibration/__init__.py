"""Hand range, twin identification, table and object registration, sim-versus-real comparison."""

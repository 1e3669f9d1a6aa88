"""Plants that produce a TaskSpaceState."""

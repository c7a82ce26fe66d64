"""Contact-network topology on host arrays (numpy). Under construction."""

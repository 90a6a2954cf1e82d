"""lanekeep.sim."""

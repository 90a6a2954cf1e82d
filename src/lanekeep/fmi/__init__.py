"""lanekeep.fmi."""

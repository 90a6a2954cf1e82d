"""lanekeep.system."""

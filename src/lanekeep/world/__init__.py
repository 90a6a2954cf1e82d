"""lanekeep.world."""

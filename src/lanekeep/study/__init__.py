"""lanekeep.study."""

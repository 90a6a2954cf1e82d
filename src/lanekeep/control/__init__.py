"""lanekeep.control."""

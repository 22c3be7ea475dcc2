"""Monte-Carlo experiments against the Cramér-Rao bound (no plotting here)."""

"""Analysis: Allan variance, noise identification, evaluation against truth."""

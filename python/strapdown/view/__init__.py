"""strapdown view: the live web view (server, sources, the page in static/)."""

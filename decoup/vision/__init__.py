"""Vision: PointNet ensembles that turn point clouds into object state."""

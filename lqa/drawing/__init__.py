"""Pictures: snapshots, movies, the lattice's Figure 2 style and the live view."""

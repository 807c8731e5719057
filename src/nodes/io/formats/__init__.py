"""Point-format families: each module registers its formats (see ``..registry``)."""

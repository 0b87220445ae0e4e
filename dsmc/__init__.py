"""dsmc: direct simulation Monte Carlo of inelastic hard spheres (Enskog, section 4 of Brey, Dufty & Santos 1997)."""

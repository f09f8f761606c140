"""Raw tracking made usable: skeleton cleaning, left/right label conventions, grasp points on an object image."""

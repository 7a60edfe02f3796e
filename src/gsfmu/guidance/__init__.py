"""What the vehicle is asked to follow: the trimming-trajectory reference and missions."""

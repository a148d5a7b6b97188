"""Control laws: the super-twisting algorithm (paper eq. 3.3) and the four-channel HOSMC."""

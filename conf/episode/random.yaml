# Random episodes of the chosen tier (easy / medium / hard), fixed by seed.
name: random

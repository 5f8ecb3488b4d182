# F = 0: the open-loop plant, a reference row.
name: zero

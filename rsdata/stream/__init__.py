"""Online inference (the thesis's Algorithm 2): frames in, commands and a growing knowledge graph out."""

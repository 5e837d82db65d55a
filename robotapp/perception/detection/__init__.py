"""Detection (paper III-A, III-B): region proposals (ground removal, clustering, local
sliding templates), the depth encoding and the Fast R-CNN detector."""

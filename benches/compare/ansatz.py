"""The shape of qsac's re-uploading ansatz (``qsac_circuits::templates::reuploading``), shared
by the comparison scripts: the CNOT ring and the trainable-parameter count."""


def ring(n):
    """The CNOT ring ``(0,1), (1,2), ..., (n-1,0)``; just ``(0,1)`` on 2 qubits."""
    if n < 2:
        return []
    if n == 2:
        return [(0, 1)]
    return [(i, (i + 1) % n) for i in range(n)]


def n_params(n, layers):
    """``RX RY RZ`` per qubit in every layer but the last, which has ``RY RZ``."""
    return 3 * n * (layers - 1) + 2 * n

import torch

from pmdc.learning.nets import BatchedMLP


def test_the_batched_ensemble_equals_separate_networks() -> None:
    network = BatchedMLP(5, [4, 8, 3], torch.Generator().manual_seed(0))
    inputs = torch.randn(5, 7, 4)
    batched = network(inputs)
    for member in range(5):
        hidden = torch.relu(inputs[member] @ network.weights[0][member] + network.biases[0][member])
        alone = hidden @ network.weights[1][member] + network.biases[1][member]
        torch.testing.assert_close(batched[member], alone)
    # Different initial weights: the members disagree before any training.
    assert batched.std(dim=0).mean() > 1e-3

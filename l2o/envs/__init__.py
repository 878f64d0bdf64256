"""Plants: batched TorchRL environments that the controller acts on."""

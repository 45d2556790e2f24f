"""The names hiwalk-train's options choose between, declared where its command line reads them without loading
the config schema (pydantic) or torch: `--help` stays light."""

ARCHS = ("lstm", "gru", "mlp", "cnn1d")  # the network families hiwalk.train.models builds
PRESETS = ("default", "paper")

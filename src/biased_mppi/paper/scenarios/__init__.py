"""The paper's scenarios: a plant, a nominal model, a cost, proposals and metrics, bundled per experiment."""

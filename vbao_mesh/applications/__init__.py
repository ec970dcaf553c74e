"""The paper's other uses of the same counts: viewpoint selection and importance, colour AO,
saliency, hidden-face removal, and result files."""

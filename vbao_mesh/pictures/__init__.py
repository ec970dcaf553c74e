"""Headless pictures: the item buffer shaded by numpy (render, NPR), laid out into the paper's
figures and written as PNG with Pillow."""

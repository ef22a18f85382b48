"""slungload.sim"""

"""slungload.model"""

"""slungload.metrics"""

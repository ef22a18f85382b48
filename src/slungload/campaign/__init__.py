"""slungload.campaign"""

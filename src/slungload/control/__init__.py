"""slungload.control"""

"""slungload.report"""

"""host_c"""

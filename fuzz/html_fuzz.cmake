demian_fuzz(html_fuzz view/html.cc)

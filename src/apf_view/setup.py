"""Install rules for the apf_view ament_python package."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'apf_view'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='APF quadrotor maintainers',
    maintainer_email='maintainers@apf-quadrotor.invalid',
    description=(
        'Live view of the graph for Foxglove (WebSocket and MCAP, foxglove-sdk): vehicles, '
        'obstacles, scans, maps and plans.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'foxglove_view = apf_view.node:main',
        ],
    },
)
